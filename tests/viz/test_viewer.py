"""The HTML viewer: its data and controls, checked in a real headless chromium (selenium)."""

from __future__ import annotations

import base64
import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from spaformer.viz.viewer import FOG, MAX_TRIANGLES, viewer_html, write_viewer

PARTS = [np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]) + i for i in range(3)]
ORDER = [2, 0, 1]


def page_data(text: str) -> dict:
    m = re.search(r'<script id="data" type="application/json">(.*?)</script>', text, re.S)
    assert m is not None
    return json.loads(m.group(1))


def test_page_embeds_parts_steps_and_errors_and_loads_nothing_from_outside():
    text = viewer_html(PARTS, ORDER, names=["a", "b", "</script>c"], errors=[0.5, np.nan, 0.001])
    data = page_data(text)
    assert [p["step"] for p in data["parts"]] == [1, 2, 0]
    assert [p["error"] for p in data["parts"]] == [0.5, None, 0.001]
    assert data["parts"][2]["name"] == "</script>c" and data["hasGT"] is False
    assert data["parts"][1]["pred"] == [1.0, 1, 1, 2, 1, 1, 1, 2, 1]
    assert not re.search(r"(src|href)\s*=\s*[\"']?(https?:)?//", text)  # nothing fetched


def test_bad_arguments():
    with pytest.raises(ValueError, match="permutation"):
        viewer_html(PARTS, [0, 0, 1])
    with pytest.raises(ValueError, match="2 ground-truth parts for 3"):
        viewer_html(PARTS, ORDER, gt_parts=PARTS[:2])
    with pytest.raises(ValueError, match="part 1 must be a finite"):
        viewer_html([PARTS[0], np.zeros((2, 2))], [0, 1])


def _browser():
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    driver = shutil.which("chromedriver")
    if not chromium or not driver:
        pytest.skip("no headless browser: install Debian's chromium and chromium-driver "
                    "(apt-get install chromium chromium-driver) to run the viewer test")
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed (test extra)")
    from selenium.webdriver.chrome.service import Service

    opts = webdriver.ChromeOptions()
    opts.binary_location = chromium
    for flag in ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=900,600"):
        opts.add_argument(flag)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    return webdriver, opts, Service(driver)


def _box(center, size=0.3):
    """A cube mesh: 8 vertices, 12 triangles."""
    c = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], dtype=float) * size / 2
    faces = [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1], [2, 3, 7], [2, 7, 6],
             [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    return c + np.asarray(center, dtype=float), np.array(faces)


def test_page_carries_meshes_flags_and_metrics():
    meshes = [_box((i, 0, 0)) for i in range(3)]
    data = page_data(viewer_html(PARTS, ORDER, meshes=meshes, correct=[True, False, True],
                                 metrics={"PA": 200 / 3, "SR": 0.0, "SCD": 12.345}, summary="3 parts"))
    assert data["hasMesh"] is True and len(data["parts"][0]["predMesh"]["f"]) == 36
    assert [p["correct"] for p in data["parts"]] == [True, False, True]
    assert data["summary"] == "PA 66.7% · SR 0.0% · SCD×1e3 12.345 · 3 parts"
    too_big = [(np.zeros((3, 3)), np.zeros((MAX_TRIANGLES + 1, 3), dtype=int))] + [None, None]
    assert page_data(viewer_html(PARTS, ORDER, meshes=too_big))["hasMesh"] is False  # points only
    with pytest.raises(ValueError, match="face index outside its 8 vertices"):
        viewer_html(PARTS, ORDER, meshes=[(meshes[0][0], meshes[0][1] + 1), None, None])


def _pixels_near(js, color, tol=0.35):
    """The most frequent canvas colour (RGB 0..1) among the pixels within ``tol`` of ``color`` (the
    inside of the drawn points; their antialiased edges mix with white), and how many pixels are near."""
    return js("""
        var c = document.getElementById('canvas'), d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
        var col = arguments[0], tol = arguments[1], counts = {}, n = 0, best = null;
        for (var i = 0; i < d.length; i += 4) {
          var r = d[i] / 255, g = d[i + 1] / 255, b = d[i + 2] / 255;
          if (Math.hypot(r - col[0], g - col[1], b - col[2]) < tol) {
            var key = [d[i], d[i + 1], d[i + 2]].join(','); counts[key] = (counts[key] || 0) + 1; n++;
            if (best === null || counts[key] > counts[best]) { best = key; }
          }
        }
        return [best === null ? [0, 0, 0] : best.split(',').map(function (v) { return v / 255; }), n];""",
              list(color), tol)


def test_viewer_in_headless_chromium(tmp_path):
    from selenium.webdriver.common.action_chains import ActionChains
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select

    webdriver, opts, service = _browser()
    opts.add_argument(f"--user-data-dir={tmp_path / 'profile'}")
    rng = np.random.default_rng(0)
    pred = [rng.normal(i, 0.2, (40 + 10 * i, 3)) for i in range(3)]
    gt = [p + np.array([0.0, 2.0, 0.0]) for p in pred]
    page = write_viewer(tmp_path / "viewer.html", pred, ORDER, gt_parts=gt, errors=[0.1, 0.2, 0.003],
                        correct=[False, False, True], metrics={"PA": 100 / 3, "SR": 0.0, "SCD": 4.2})
    nogt = write_viewer(tmp_path / "nogt.html", pred, ORDER)
    meshed = write_viewer(tmp_path / "mesh.html", pred, ORDER, meshes=[_box((i, i, 0)) for i in range(3)])
    driver = webdriver.Chrome(options=opts, service=service)
    try:
        driver.get(Path(page).as_uri())
        js = driver.execute_script
        assert js("return window.spaViewer.drawnPoints") == 40 + 50 + 60
        assert driver.find_element("id", "summary").text == "PA 33.3% · SR 0.0% · SCD×1e3 4.200"
        canvas = driver.find_element("id", "canvas")
        home = canvas.screenshot_as_png
        slider = driver.find_element("id", "step")
        # steps count from 0 as in poses.json: step 0 shows only part ORDER[0] = 2 (60 points), highlighted
        js("arguments[0].value = 0; arguments[0].dispatchEvent(new Event('input'));", slider)
        assert js("return [window.spaViewer.drawnPoints, window.spaViewer.highlighted]") == [60, 2]
        assert driver.find_element("id", "steplabel").text == "step 0: part 2 (1 of 3 parts)"
        assert canvas.screenshot_as_png != home
        js("window.spaViewer.setStep(2)")
        assert js("return window.spaViewer.highlighted") == ORDER[2]
        rows = driver.find_elements("css selector", "#parts tr")
        assert "current" in rows[ORDER[2]].get_attribute("class")
        assert [r.find_elements("tag name", "td")[2].text for r in rows] == ["1", "2", "0"]
        assert [r.find_elements("tag name", "td")[4].text for r in rows] == ["\u2717", "\u2717", "\u2713"]
        # click a row: that part is hidden, click again: shown
        rows[0].click()
        assert js("return [window.spaViewer.drawnPoints, window.spaViewer.hidden[0]]") == [110, True]
        assert "off" in rows[0].get_attribute("class")
        rows[0].click()
        assert js("return window.spaViewer.drawnPoints") == 150
        # the view menu: GT alone, both overlaid, side by side
        mode = Select(driver.find_element("id", "mode"))
        mode.select_by_value("gt")
        assert js("return window.spaViewer.mode") == "gt" and canvas.screenshot_as_png != home  # GT is 2 higher
        mode.select_by_value("overlay")
        assert js("return window.spaViewer.drawnPoints") == 300
        overlay = canvas.screenshot_as_png
        mode.select_by_value("side")
        assert js("return window.spaViewer.drawnPoints") == 300 and canvas.screenshot_as_png != overlay
        mode.select_by_value("pred")
        assert canvas.screenshot_as_png == home
        # orbit by a drag, pan by a shift-drag, zoom by the wheel, then reset: the first picture again
        ActionChains(driver).click_and_hold(canvas).move_by_offset(80, 30).release().perform()
        view = js("return window.spaViewer.view")
        assert view["yaw"] != -0.6 and view["pan"] == [0, 0]
        ActionChains(driver).key_down(Keys.SHIFT).click_and_hold(canvas).move_by_offset(40, 0).release() \
            .key_up(Keys.SHIFT).perform()
        panned = js("return window.spaViewer.view")
        assert panned["pan"][0] > 0 and panned["yaw"] == view["yaw"]
        js("arguments[0].dispatchEvent(new WheelEvent('wheel', {deltaY: -500, bubbles: true}))", canvas)
        assert js("return window.spaViewer.view.zoom") > 1
        driver.find_element("id", "reset").click()
        assert js("return window.spaViewer.view") == {"yaw": -0.6, "pitch": 0.35, "zoom": 1, "pan": [0, 0]}
        assert canvas.screenshot_as_png == home
        # colours: each part's points are its swatch colour, at most lightened by the fog (never darker):
        # channel c becomes c + w (1 - c) with w <= FOG, up to 1/255 of rounding
        from spaformer.viz.render import part_colors

        for color in part_colors(3):
            seen, n = _pixels_near(js, color)
            seen = np.asarray(seen)
            assert n > 50 and (seen >= color - 0.01).all() and (seen <= color + FOG * (1 - color) + 0.01).all(), \
                (color, seen, n)
        errs = [r.find_elements("tag name", "td")[3].text for r in rows]
        assert errs == ["1.00e-1", "2.00e-1", "3.00e-3"]
        shot = tmp_path / "viewer.png"
        driver.save_screenshot(str(shot))
        png = shot.read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 2000
        assert js("return window.spaViewer.errors.length") == 0
        # meshes: the checkbox draws the 3 x 12 triangles instead of the points
        driver.get(Path(meshed).as_uri())
        driver.find_element("id", "mesh").click()
        assert js("return [window.spaViewer.drawnTriangles, window.spaViewer.drawnPoints]") == [36, 0]
        # a page without GT: the GT views and the meshes are disabled, the errors read n/a
        driver.get(Path(nogt).as_uri())
        assert [o.is_enabled() for o in Select(driver.find_element("id", "mode")).options] == \
            [True, False, False, False]
        assert driver.find_element("id", "mesh").is_enabled() is False
        first_row = driver.find_elements("css selector", "#parts tr")[0]
        assert first_row.find_elements("tag name", "td")[3].text == "n/a"
        # a phone-sized window: the list goes under the 3D view, full width
        driver.set_window_size(390, 800)
        side = js("var r = document.getElementById('side').getBoundingClientRect(); return [r.top, r.width]")
        view_box = js("return document.getElementById('view').getBoundingClientRect().bottom")
        assert side[0] >= view_box - 1 and side[1] >= 350
        assert js("return window.spaViewer.drawnPoints") == 150
        logs = [e for e in driver.get_log("browser") if e["level"] in ("SEVERE", "ERROR")]
        assert logs == []
        # a non-blank canvas: some pixels are not white
        data_url = js("return document.getElementById('canvas').toDataURL('image/png')")
        assert len(base64.b64decode(data_url.split(",", 1)[1])) > 1000
    finally:
        driver.quit()
