"""The monitor page in a real browser (Debian's chromium via chromium-driver) over a short
simulated run of the ``mini`` scenario, teach then repeat, driven from the page's buttons: the
page loads, the picture updates at ≥ 5 Hz, the state label follows the supervisor, the plots
grow, the stop button stops the robot, and a request without the token is refused.

``SNAPNAV_MONITOR_SCREENSHOT=docs/img/monitor.png`` also saves the page in mid-repeat there.
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest

from monitor_browser import available, chromium

pytestmark = pytest.mark.slow
if available():
    pytest.skip(available(), allow_module_level=True)
pytest.importorskip("aiohttp")
pytest.importorskip("mujoco")

TOKEN = "browser-test-token"


def wait_for(cond: Callable[[], Any], timeout_s: float, what: str) -> Any:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        got = cond()
        if got:
            return got
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture(scope="module")
def live() -> Iterator[tuple[Any, Any, Any, Any]]:
    from snapnav.monitor import MonitorHub, serve
    from snapnav.monitor.session import SimSession
    from snapnav.sim.scenarios import make_scenario
    from snapnav.sim.simulation import limit_matcher_threads

    limit_matcher_threads(1)
    hub = MonitorHub(image_hz=10.0)
    server = serve(hub, "127.0.0.1", 0, TOKEN)
    session = SimSession(make_scenario("mini"), hub, "dense", realtime=True, max_s=120.0)
    thread = threading.Thread(target=session.run, daemon=True)
    thread.start()
    with chromium() as driver:
        driver.get(server.url)
        yield driver, hub, session, server
    session.close()
    thread.join(10)
    server.close()


def label(driver: Any) -> str:
    return str(driver.execute_script("return window.snapnav.state"))


def click(driver: Any, button: str) -> None:
    driver.find_element("id", button).click()


def test_teach_from_the_page(live: Any) -> None:
    driver, _hub, session, _ = live
    wait_for(lambda: driver.execute_script("return window.snapnav.updates") > 0, 10, "a update")
    assert driver.title == "snapnav monitor"
    click(driver, "btn-start-teach")
    wait_for(lambda: label(driver) == "teaching", 5, "the label to say teaching")
    wait_for(lambda: session.path is not None, 30, "the teach to end")
    assert len(session.path) > 50


def test_repeat_pictures_state_and_plots(live: Any) -> None:
    driver, hub, _session, _ = live
    click(driver, "btn-start-repeat")
    seen: set[str] = set()

    def repeating() -> bool:
        seen.add(label(driver))
        return label(driver) == "repeating"

    wait_for(repeating, 10, "the label to say repeating")
    n0 = driver.execute_script("return window.snapnav.samples")
    time.sleep(3.0)
    times = driver.execute_script("return window.snapnav.imageTimes")
    recent = [t for t in times if t >= times[-1] - 2000.0]
    rate = (len(recent) - 1) / ((recent[-1] - recent[0]) / 1000.0)
    assert rate >= 5.0, f"the picture updated at {rate:.1f} Hz"
    n1 = driver.execute_script("return window.snapnav.samples")
    assert n1 > n0 + 10  # the plots grow
    drawn = driver.execute_script(
        "const c = document.getElementById('plot-mag');"
        "const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;"
        "let n = 0; for (let i = 3; i < d.length; i += 4) n += d[i] > 0; return n;"
    )
    assert drawn > 500
    # the label follows the supervisor: what the page shows is what the navigator said last
    nav_state = hub.since(0, 0)[0][-1].state

    def follows() -> bool:
        return label(driver) == hub.since(0, 0)[0][-1].state

    wait_for(follows, 2, f"the label to show {nav_state}")
    events = driver.execute_script("return document.getElementById('events').innerText")
    assert "start_localize" in events
    assert "localized" in events
    assert driver.find_element("id", "camera").get_attribute("src").startswith("blob:")
    assert driver.find_element("id", "target").get_attribute("src").startswith("blob:")
    shot = os.environ.get("SNAPNAV_MONITOR_SCREENSHOT")
    if shot:
        driver.save_screenshot(shot)


def test_stop_button_stops_the_robot(live: Any) -> None:
    driver, hub, session, _ = live
    assert session.mode == "repeat"
    click(driver, "btn-stop")
    wait_for(lambda: session.log.stops, 2, "the stop to reach the loop")
    log = session.log
    applied = log.stops[0]
    wait_for(lambda: len(log.stamps) > 3 and log.stamps[-3] >= applied, 2, "ticks after it")
    k = log.stamps.index(applied)
    # the command is zero from the first tick after the stop arrived (sim time)
    assert applied - hub.stop_requested_at <= 0.1 + 1e-9
    assert all(c == (0.0, 0.0) for c in log.command[k:])
    v0 = max(abs(v) for v in log.speed[max(0, k - 3) : k + 1])
    # …and the robot is at rest as fast as its motors can brake (1 m/s², the simulated motors)
    at_rest = wait_for(
        lambda: next((t for t, v in zip(log.stamps[k:], log.speed[k:], strict=False)
                      if abs(v) < 1e-3), None),
        5, "the robot to come to rest",
    )  # fmt: skip
    dt = log.stamps[1] - log.stamps[0]
    rest_s = at_rest + dt - applied  # speeds are logged at the end of their tick
    assert rest_s <= 0.2 + v0 / 1.0 + 1e-9
    wait_for(lambda: label(driver) == "idle", 3, "the label to say idle")
    assert driver.find_element("id", "stopped").is_displayed()
    # whatever the page does afterwards: it goes away; the robot stays stopped
    driver.get("about:blank")
    n = len(log.stamps)
    wait_for(lambda: len(log.stamps) > n + 5, 5, "more ticks")
    assert all(c == (0.0, 0.0) for c in log.command[k:])
    assert hub.stopped
    print(f"stop: zero command {applied - hub.stop_requested_at:.2f} s (sim) after it arrived, "
          f"robot at rest {rest_s:.2f} s after that, from {v0:.2f} m/s")  # fmt: skip


def test_requests_without_the_token_are_refused(live: Any) -> None:
    driver, hub, session, server = live
    base = f"http://127.0.0.1:{server.port}"
    driver.get(base + "/")
    assert "needs its token" in driver.page_source
    driver.get(server.url)
    wait_for(lambda: driver.execute_script("return window.snapnav.updates") > 0, 10, "a update")
    status = driver.execute_async_script(
        "const done = arguments[arguments.length - 1];"
        "fetch('/api/control', {method: 'POST', headers: {'Content-Type': 'application/json'},"
        " body: JSON.stringify({command: 'start_repeat'})}).then(r => done(r.status));"
    )
    assert status == 401
    assert hub.commands() == []
    assert session.mode == "idle"
    assert not math.isnan(hub.stop_requested_at)
