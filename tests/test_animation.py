"""The whirling hose's animation: a GIF from centreline histories, embedded and linked."""

import numpy as np
import pandas as pd
from PIL import Image as PILImage

from vibench import _animation
from vibench import _report as rp


def _hist(schemes=("spacetime-vi", "diffrax-tsit5"), nodes=4, frames=30):
    out = []
    t = np.linspace(0.0, 1.0, frames)
    s = np.linspace(0.0, 1.0, nodes)
    for scheme in schemes:
        cols = {"scheme": scheme, "t": t}
        for k in range(nodes):
            cols[f"case_r{k}_x"] = s[k] + 0 * t
            cols[f"case_r{k}_y"] = 0.1 * s[k] ** 2 * np.cos(6 * t)
            cols[f"case_r{k}_z"] = 0.1 * s[k] ** 2 * np.sin(6 * t)
        out.append(pd.DataFrame(cols))
    return pd.concat(out, ignore_index=True)


def test_gif_has_every_frame_side_by_side(tmp_path, monkeypatch):
    monkeypatch.setattr(_animation, "FRAMES", 6)
    path = tmp_path / "w.gif"
    assert _animation.whirl_gif(_hist(), path, "hose")
    with PILImage.open(path) as im:
        assert im.n_frames == 6
        assert im.size[0] == 2 * _animation.PANEL_PX  # one panel per scheme


def test_nothing_to_draw_writes_nothing(tmp_path):
    empty = pd.DataFrame({"scheme": ["a"], "t": [0.0]})
    assert not _animation.whirl_gif(empty, tmp_path / "w.gif", "hose")
    assert not (tmp_path / "w.gif").exists()


def test_report_embeds_and_links(tmp_path, monkeypatch):
    monkeypatch.setattr(_animation, "FRAMES", 3)
    hist = _hist(schemes=("spacetime-vi",))
    anim = rp.Animation("hose-motion", "the hose",
                        lambda p: _animation.whirl_gif(hist, p, "hose"))
    assert anim.write(tmp_path / "hose-motion.gif")
    md = rp.to_markdown([anim])
    assert "(figures/hose-motion.gif)" in md
    page = rp.to_html([anim], tmp_path)
    assert page.count("data:image/gif;base64,") == 1
