"""The session replay page with the laparoscope's video (pure text, no Drake).

Meshcat's static replay (``StaticHtml``) shows the recorded scene; :func:`replay_with_video` adds
the recorded trial's laparoscope video to it, collapsed in a corner (``<details>``, so the page
still opens on the 3-D view) as an HTML5 ``<video>`` with a path relative to the page.
"""

from __future__ import annotations

from pathlib import Path

from iras_drake.view.video import find_video

#: The id of the video element in the page.
VIDEO_ID = "iras-laparoscope-video"


def replay_with_video(html: str, page: str | Path, trial_file: str | Path | None) -> str:
    """``html`` (a replay page to be written at ``page``) with the video beside ``trial_file``
    added (unchanged when that trial has no video)."""
    from html import escape

    from iras_drake.evaluation.report import relative_src

    video = find_video(trial_file) if trial_file is not None else None
    if video is None:
        return html
    src = escape(relative_src(video, Path(page).parent), quote=True)
    block = (
        '<details style="position:fixed;left:8px;bottom:8px;z-index:1000;background:rgba(20,20,20,0.85);'
        'color:#eee;font:13px sans-serif;padding:4px 8px;border-radius:4px">'
        f"<summary>Laparoscope video ({escape(Path(trial_file).stem)})</summary>"
        f'<video id="{VIDEO_ID}" controls preload="metadata" width="480" src="{src}"></video></details>'
    )
    i = html.rfind("</body>")
    return html[:i] + block + html[i:] if i >= 0 else html + block


def guided_trial(trials: list[dict]) -> str | None:
    """The file of the last guided trial among a session's trial figures (the one replayed)."""
    files = [c["file"] for c in trials if c.get("phase") == "guided"]
    return files[-1] if files else None


def trial_videos(trials: list[dict]) -> list[tuple[str, Path]]:
    """(label, video) of each trial figure (``file``, ``phase``) that has a video beside it."""
    out = []
    for c in trials:
        v = find_video(c["file"])
        if v is not None:
            out.append((Path(c["file"]).stem.replace("_", " "), v))
    return out
