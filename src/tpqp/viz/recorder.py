"""A MeshCat window that records the scene instead of talking to a server.

``meshcat.Visualizer`` sends every drawing command through a *window* whose only required
method is ``send(command)``. The stock ``ViewerWindow`` forwards the lowered command to
meshcat's zmq server, which keeps a scene tree (one object, a list of properties, one
transform and one animation per path) and, on ``get_scene``, replays that tree into a
static HTML page. :class:`Recorder` keeps the same scene tree in process, with the same
update rules as the server's ``handle_zmq``, and builds the static page itself, so a whole
scene (Pinocchio's ``MeshcatVisualizer``, ``meshcat.animation.Animation``) can be written to
one self-contained HTML file without any server or network::

    vis = meshcat.Visualizer(window=Recorder())
    vis["box"].set_object(meshcat.geometry.Box([1, 1, 1]))
    html = vis.static_html()

The page inlines the viewer bundle ``viewer/dist/main.min.js`` that ships with meshcat-python
and the msgpack commands as base64 strings. Unlike the server's page, which decodes each
command with an asynchronous ``fetch`` of a data URI (so two commands on one path may run
out of order), the page decodes the commands synchronously, in the order of the scene tree.
"""

from __future__ import annotations

import base64
import html
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import meshcat
import numpy as np
import umsgpack
from meshcat.servers.tree import SceneTree, find_node, walk

from tpqp.errors import RecorderError

VIEWER_BUNDLE = Path(meshcat.__file__).resolve().parent / "viewer" / "dist" / "main.min.js"
COMMAND_TYPES = ("set_object", "set_transform", "set_property", "set_animation", "delete")
COMMANDS_ELEMENT_ID = "tpqp-meshcat-commands"

# three.js typed-array extension codes used by meshcat's msgpack encoding
_EXT_DTYPES: dict[int, Any] = {
    0x12: np.uint8,
    0x15: np.int32,
    0x16: np.uint32,
    0x17: np.float32,
}


def _split_path(path: str) -> list[str]:
    return [entry for entry in path.split("/") if entry]


class Recorder:
    """Stand-in for ``meshcat.visualizer.ViewerWindow`` that records the scene tree.

    The tree follows the server's rules: ``set_object`` replaces a path's object and clears its
    properties, ``set_property`` appends, ``set_transform`` and ``set_animation`` replace, and
    ``delete`` removes a subtree (the whole tree for the empty path).

    Attributes:
        commands_received: number of commands sent to this window so far.
    """

    web_url: str | None = None

    def __init__(self) -> None:
        self._tree = SceneTree()
        self.commands_received = 0

    # -- the ViewerWindow interface used by meshcat.Visualizer -----------------------------------
    def send(self, command: Any) -> None:
        """Record one meshcat command (anything with a ``lower()`` returning a dict).

        Raises:
            RecorderError: the command type is not a drawing command (e.g. ``capture_image``).
        """
        lowered = command.lower()
        kind = lowered.get("type")
        if kind not in COMMAND_TYPES:
            raise RecorderError(
                f"meshcat command '{kind}' needs a live server; the recorder supports "
                f"{list(COMMAND_TYPES)}"
            )
        path = _split_path(lowered.get("path", ""))
        packed = umsgpack.packb(lowered)
        self.commands_received += 1
        if kind == "delete":
            if path:
                parent = find_node(self._tree, path[:-1])
                parent.pop(path[-1], None)
            else:
                self._tree = SceneTree()
            return
        node = find_node(self._tree, path)
        if kind == "set_object":
            node.object = packed
            node.properties = []
        elif kind == "set_property":
            node.properties.append(packed)
        elif kind == "set_transform":
            node.transform = packed
        else:  # set_animation
            node.animation = packed

    def get_scene(self) -> str:
        """Static HTML of the recorded scene (what ``Visualizer.static_html()`` returns)."""
        return self.static_html()

    def open(self) -> Recorder:
        raise RecorderError("a Recorder has no server to open in a browser; write static_html()")

    def wait(self) -> str:
        raise RecorderError("a Recorder has no browser connection to wait for")

    def get_image(self, *args: Any) -> Any:
        raise RecorderError("capturing an image needs a live MeshCat server and a browser")

    def close(self) -> None:
        """Nothing to release (present for symmetry with live windows)."""

    # -- scene export ----------------------------------------------------------------------------
    def scene_commands(self) -> list[bytes]:
        """The msgpack commands that rebuild the scene.

        As in the server's ``send_scene``, each node contributes its object, then its properties
        and its transform, a parent before its children; unlike it, animations come last. The
        viewer binds an animation to the objects present when it loads and three.js' mixer
        only writes a property when the animated value differs from the last one it saw, so a
        ``set_property`` arriving after the animation (e.g. ``visible``) could otherwise hide
        an animated change when the page opens at a given time.
        """
        commands: list[bytes] = []
        animations: list[bytes] = []
        for node in walk(self._tree):
            if node.object is not None:
                commands.append(node.object)
            commands.extend(node.properties)
            if node.transform is not None:
                commands.append(node.transform)
            if node.animation is not None:
                animations.append(node.animation)
        return commands + animations

    def static_html(
        self, title: str = "MeshCat", overlay_html: str = "", extra_script: str = ""
    ) -> str:
        """A self-contained HTML page showing the recorded scene.

        Args:
            title: page title.
            overlay_html: HTML placed above the 3D pane (legend, run summary).
            extra_script: JavaScript run after the scene is loaded (``viewer`` is defined).
        """
        bundle = VIEWER_BUNDLE.read_text(encoding="utf-8")
        encoded = [base64.b64encode(data).decode("ascii") for data in self.scene_commands()]
        commands_json = json.dumps(encoded)
        return _PAGE_TEMPLATE.format(
            title=html.escape(title),
            bundle=bundle,
            element_id=COMMANDS_ELEMENT_ID,
            commands=commands_json,
            overlay=overlay_html,
            extra_script=extra_script,
        )


_PAGE_TEMPLATE = """<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
{overlay}
<script>
{bundle}
</script>
<script type="application/json" id="{element_id}">{commands}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
(function () {{
  var encoded = JSON.parse(document.getElementById("{element_id}").textContent);
  for (var i = 0; i < encoded.length; i++) {{
    var text = atob(encoded[i]);
    var bytes = new Uint8Array(text.length);
    for (var j = 0; j < text.length; j++) {{ bytes[j] = text.charCodeAt(j); }}
    viewer.handle_command_bytearray(bytes);
  }}
}})();
{extra_script}
</script>
</body>
</html>
"""


# -- reading a page back (tests, tools) ---------------------------------------------------------
def _plain(value: Any) -> Any:
    """Replace msgpack typed-array extensions by numpy arrays, recursively."""
    if isinstance(value, umsgpack.Ext) and value.type in _EXT_DTYPES:
        return np.frombuffer(value.data, dtype=_EXT_DTYPES[value.type])
    if isinstance(value, dict):
        return {key: _plain(item) for key, item in value.items()}
    if isinstance(value, list):
        return [_plain(item) for item in value]
    return value


def iter_page_commands(page: str) -> Iterator[dict[str, Any]]:
    """Decode the commands embedded in a page written by :meth:`Recorder.static_html`.

    Typed arrays (vertex buffers, compact animation tracks) come back as numpy arrays.

    Raises:
        RecorderError: the page holds no recorder command block.
    """
    match = re.search(
        rf'<script type="application/json" id="{COMMANDS_ELEMENT_ID}">(.*?)</script>',
        page,
        flags=re.DOTALL,
    )
    if match is None:
        raise RecorderError(f"no '{COMMANDS_ELEMENT_ID}' command block in the page")
    for encoded in json.loads(match.group(1)):
        yield _plain(umsgpack.unpackb(base64.b64decode(encoded)))
