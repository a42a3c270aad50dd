"""What a run says while it goes (`jmpm run`, `jmpm.simulate(..., progress=True)`): before it
starts, its step count; compilation as a stage of its own, with its duration; after the first
chunk of frames, an estimate of the wall time left (the chunk's time per step times the steps
left); then a bar over the frames.  Everything goes to a text stream (stderr by default); the
numbers of the run are not touched.
"""

from __future__ import annotations

import sys

from tqdm.auto import tqdm

from jmpm.problem.scene import Scene


def describe_steps(scene: Scene) -> str:
    """``"N steps of dt s"`` (uniform) or ``"N graded steps up to dt s"`` for `scene`."""
    if scene.step_schedule is None:
        return f"{scene.n_steps:,} steps of {scene.time_step:.6g} s"
    return f"{scene.n_steps_taken:,} graded steps up to {scene.time_step:.6g} s"


def format_seconds(seconds: float) -> str:
    """A duration for people: ``"4.2 s"``, ``"3 min 20 s"``, ``"2 h 05 min"``."""
    if seconds < 60.0:
        return f"{seconds:.2g} s" if seconds < 10.0 else f"{seconds:.0f} s"
    minutes, sec = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {sec:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class RunProgress:
    """The messages and the frame bar of one run (see the module docstring).

    Args:
        scene: the scene being run.
        first_frame: the frames already done (a resumed run).
        show_bar: draw the bar (the messages are always written).
        file: the text stream (default `sys.stderr`).
    """

    def __init__(self, scene: Scene, *, first_frame: int = 0, show_bar: bool = True, file=None):
        self.scene = scene
        self.file = file if file is not None else sys.stderr
        self._steps_left = None
        self._estimated = False
        self.bar = tqdm(total=scene.n_frames, initial=first_frame, unit="frame", file=self.file, dynamic_ncols=True,
                        disable=not show_bar, mininterval=0.2, desc="compiling")

    def say(self, text: str) -> None:
        """Write one line above the bar."""
        self.bar.write(text, file=self.file)

    def compiled(self, seconds: float) -> None:
        """The compilation of a chunk's program took `seconds` [s]."""
        self.say(f"compiled in {format_seconds(seconds)}")
        self.bar.set_description_str("running", refresh=True)

    def chunk(self, chunk: dict) -> None:
        """A chunk of `jmpm.run.simulate.simulate_chunks` is done: the bar moves, and after the
        first chunk that took steps the estimate of the time left is written."""
        if self._steps_left is None:
            self._steps_left = self.scene.n_steps - chunk["steps_before"]
        self._steps_left -= chunk["steps"]
        if not self._estimated and chunk["steps"] > 0 and self._steps_left > 0:
            per_step = chunk["run_seconds"] / chunk["steps"]
            self.say(f"estimated wall time left: {format_seconds(per_step * self._steps_left)} "
                     f"({1e3 * per_step:.3g} ms a step, from the first {chunk['steps']:,} steps)")
            self._estimated = True
        self.bar.set_postfix_str(f"t = {chunk['times'][-1]:.6g} s", refresh=False)
        self.bar.update(len(chunk["times"]))

    def close(self) -> None:
        """End the bar."""
        self.bar.close()


__all__ = ["RunProgress", "describe_steps", "format_seconds"]
