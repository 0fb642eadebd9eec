"""What the replay page shows beside the 3-D scene: the overlay with the run's headline figures
and the colour legend, and the script of its status line (the state at the keyframe shown).
The scene and its animation are :mod:`tpqp.viz.replay`."""

from __future__ import annotations

import html
import json
from collections.abc import Sequence

import numpy as np

from tpqp.report import summary_lines
from tpqp.runs import RunRecord, json_safe


def overlay_html(run: RunRecord) -> str:
    """The box over the scene: the run's headline figures, the colour legend, the status line."""
    lines = "<br>".join(html.escape(line) for line in summary_lines(run))
    legend = (
        '<span style="color:#2E86C1">&#9679;</span> spheres mode 1 '
        '<span style="color:#28B463">&#9679;</span> mode 2 '
        '<span style="color:#E74C3C">&#9679;</span> avoidance row active<br>'
        '<span style="color:#7F8C8D">&#9632;</span> cells mode 1 '
        '<span style="color:#E67E22">&#9632;</span> cells mode 2 '
        '<span style="color:#B3B6B7">&#9632;</span> structure (full resolution) '
        '<span style="color:#FFD900">&#9473;</span> path mode 1 '
        '<span style="color:#FF4D1A">&#9473;</span> mode 2<br>'
        '<span style="color:#FF00FF">&#9679;</span> current waypoint '
        '<span style="color:#C0392B">&#9679;</span> reference'
    )
    return (
        '<div id="tpqp-overlay" style="position:absolute;left:8px;top:8px;padding:6px 10px;'
        "background:rgba(255,255,255,0.82);font:12px monospace;border-radius:4px;"
        'pointer-events:none;max-width:46vw">'
        f"<b>{html.escape(str(run.summary.get('mission', run.directory.name)))}</b><br>"
        f"{lines}<br>{legend}<br>"
        '<span id="tpqp-status"></span></div>'
    )


def status_script(
    run: RunRecord, keys: np.ndarray, names: Sequence[str], playback_speed: float
) -> str:
    """The page's script: the status line (time, waypoint ``names``, mode, clearance) of the
    keyframe being shown, the initial playback speed, and ``#t=`` links that open paused."""
    steps = run.steps
    data = {
        "t": np.round(run.t[keys], 3).tolist(),
        "wp": np.asarray(run.arrays.get("waypoint", np.zeros(steps, int)))[keys].tolist(),
        "mode": np.asarray(run.arrays.get("mode", np.ones(steps, int)))[keys].tolist(),
        "clr": np.round(np.asarray(run.arrays.get("clearance", np.full(steps, np.nan)))[keys], 3)
        .astype(float)
        .tolist(),
        "exact": np.asarray(run.arrays.get("clearance_exact", np.ones(steps, bool)), dtype=bool)[
            keys
        ].tolist(),
        "names": list(names),
    }
    payload = json.dumps(json_safe(data)[0], allow_nan=False)  # NaN and inf: null
    return f"""
(function () {{
  var d = {payload};
  try {{ viewer.animator.mixer.timeScale = {float(playback_speed)}; }} catch (e) {{}}
  // replay.html#t=12.5 opens paused at simulated time 12.5 s
  var start = /(?:^#|&)t=([0-9.]+)/.exec(window.location.hash);
  if (start !== null) {{
    viewer.animator.pause();
    viewer.animator.seek(parseFloat(start[1]));
    viewer.animator.display_progress(parseFloat(start[1]));
  }}
  var el = document.getElementById("tpqp-status");
  function index(time) {{
    var lo = 0, hi = d.t.length - 1;
    while (lo < hi) {{
      var mid = (lo + hi + 1) >> 1;
      if (d.t[mid] <= time) lo = mid; else hi = mid - 1;
    }}
    return lo;
  }}
  function update() {{
    var i = index(viewer.animator.time || 0);
    var w = d.wp[i], name = (w >= 0 && w < d.names.length) ? d.names[w] : "";
    var c = d.clr[i] === null ? "n/a" : (d.exact[i] ? "" : ">= ") + d.clr[i].toFixed(3) + " m";
    el.textContent = "t = " + d.t[i].toFixed(1) + " s | waypoint " + w + " " + name +
      " | mode " + d.mode[i] + " | clearance " + c;
    requestAnimationFrame(update);
  }}
  requestAnimationFrame(update);
}})();
"""
