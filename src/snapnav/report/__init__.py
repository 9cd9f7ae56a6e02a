"""Reports of taught paths and runs: plots and contact sheets (an edge: it writes files)."""
