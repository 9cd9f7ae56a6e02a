"""Running the core in real time: newest-frame-wins hand-over and a describe pipeline."""
