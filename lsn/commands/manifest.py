"""The run manifest: ``OUT/lsn-run.json``, what made the frames of an ``lsn infer`` folder.

It holds lsn's version, the sha256 of the network's weights
(:func:`lsn.pipeline.confidence_domain.network_digest`: the same weights give the same
digest whatever file or device they came from) and every option that changes the outputs,
by its command-line spelling (paths made absolute: a run from another folder compares
equal). Left out are where the outputs go and how fast they are made
(:data:`NOT_OUTPUT_OPTIONS`) and, for a single pair, the pair's own files
(:data:`PAIR_FILES`: a folder may gather many pairs, one a run, each with its scan and
calibration file).

A run into a folder whose manifest differs is refused (:class:`~lsn.commands.UsageError`,
exit 2, one line naming the options that differ), so a folder never mixes frames made in
different ways and a resumed run counts as done only the frames made as it would make them;
``--overwrite`` makes every frame again and rewrites the manifest. A folder holding outputs
and no manifest (written before lsn kept one) is refused alike: what made them is not known.
The manifest is written atomically (:mod:`lsn.files`) at the run's first frame, once the
network is built, before the frame's outputs.

The recordings (``--bag``, ``--folder``: :data:`RECORDING_OPTIONS`) are recorded, the path of
one or the sorted list of several, but not compared as the other options are: a folder
gathers the frames of many recordings, run by run, so long as the other options are the
same. A folder of several recordings names each frame ``RECORDING/NAME``
(:func:`lsn.commands.frames.recording_name`: a bag's stem, a folder's name; a recording's
NAME is its left stamp in ns or its file stem); one of a single recording names them
``NAME``, as before there were several. So (:meth:`Manifest.check`):

- a folder of one recording takes only that one again (its flat names would collide with
  another's): more are refused, name the ``--out`` of several recordings from the start;
- a folder of several takes any more, and one alone too (its frames go to ``RECORDING/``);
  the manifest then lists them all (:attr:`Manifest.recordings`);
- two recordings with the same name (``a/drive.mcap``, ``b/drive.mcap``) are refused.

``--shard I/N`` and ``--ray`` are not output options: the shards of one run (a Ray run's
tasks) share a folder and its manifest.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from lsn.commands import UsageError

MANIFEST = "lsn-run.json"

NOT_OUTPUT_OPTIONS = ("command", "run", "out", "out_bag", "overwrite", "device", "threads",
                      "shard", "ray")
"""``lsn infer``'s options (argparse ``dest``) that change no frame's outputs: where they go,
whether to redo them, how fast they are made, which of them this process makes. Every other
option is recorded and compared: an option added to ``lsn infer`` that changes nothing
written belongs here."""

RECORDING_OPTIONS = ("--bag", "--folder")
"""The options naming the run's recordings: recorded, not compared (see the module)."""

PAIR_FILES = ("left", "right", "lidar", "lidar_right", "calib")
"""A single pair's own files (LEFT, RIGHT, --lidar, --lidar-right, --calib), not recorded:
the frame they make is named by LEFT; with ``--folder`` or ``--bag`` they are options of
every frame and recorded (``--lidar`` a topic, ``--calib`` every frame's)."""

PATH_OPTIONS = ("folder", "bag", "calib", "rig", "rig_right", "lidar_extrinsic", "checkpoint",
                "model", "lidar")
"""Options that may name a file or folder: recorded as its absolute path where one exists."""

SPELLING = {"left": "LEFT", "right": "RIGHT", "left_topic": "--left", "right_topic": "--right"}
"""Options whose ``dest`` is not their spelling."""


def run_options(args: argparse.Namespace) -> dict[str, Any]:
    """``{"--option": value}`` of the options of ``args`` that change the outputs (see the
    module), as JSON holds them (tuples as lists)."""
    pair = getattr(args, "folder", None) is None and getattr(args, "bag", None) is None
    options = {}
    for dest, value in sorted(vars(args).items()):
        if dest in NOT_OUTPUT_OPTIONS or (pair and dest in PAIR_FILES):
            continue
        if dest in PATH_OPTIONS:
            value = absolute(value)
            if isinstance(value, list):  # the recordings: one as its path, several sorted
                value = value[0] if len(value) == 1 else sorted(value)
        options[SPELLING.get(dest, "--" + dest.replace("_", "-"))] = value
    return json.loads(json.dumps(options, default=str))


def absolute(value: Any) -> Any:
    """A path that exists as its absolute path (str), a list of values each so; anything
    else as it is (a topic, a model's name)."""
    if isinstance(value, list):
        return [absolute(v) for v in value]
    if isinstance(value, (str, Path)) and Path(value).exists():
        return str(Path(value).resolve())
    return value


def _listed(value: Any) -> list[str]:
    """A recording option's recorded value (None, a path, a list of paths) as a list."""
    return [] if value is None else [value] if isinstance(value, str) else list(value)


def _shown(value: Any) -> str:
    if value is None:
        return "not given"
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, list):
        return " ".join(str(v) for v in value)
    return str(value)


class Manifest:
    """The manifest of the output folder ``folder`` for the run of ``args``.

    :meth:`check` compares the folder's with this run's options (refusing a difference),
    :meth:`write` records this run's, with the network's digest, at its first frame.
    """

    def __init__(self, folder: Path, args: argparse.Namespace) -> None:
        from lsn import __version__

        self.path = Path(folder) / MANIFEST
        self.overwrite = bool(args.overwrite)
        self.content = {"lsn": __version__, "options": run_options(args)}
        self.recorded: dict[str, Any] | None = None
        self.recordings = sorted(set().union(*(_listed(self.content["options"].get(option))
                                               for option in RECORDING_OPTIONS)))
        """The folder's recordings (absolute paths): this run's, with those made before
        once :meth:`check` has read them."""

    @property
    def nested(self) -> bool:
        """Whether the folder's frames are named ``RECORDING/NAME`` (several recordings)."""
        return len(self.recordings) > 1

    def _refuse(self, differences: list[str]) -> None:
        raise UsageError(f"--out {str(self.path.parent)!r}: its frames were made otherwise "
                         f"({MANIFEST}): " + "; ".join(differences)
                         + "; --overwrite makes every frame again with this run's options, or "
                         "give another --out")

    def check(self, has_outputs: bool) -> None:
        """Refuse (UsageError) a folder with outputs (``has_outputs``) whose manifest holds
        other options or another lsn, or that has none, or whose one recording is not this
        run's only one (see the module); a folder without outputs, or with ``--overwrite``,
        is not refused (its manifest is written anew). Two recordings of one name are
        refused always; :attr:`recordings` is the folder's, this run's among them."""
        if has_outputs and not self.overwrite:
            self._compare()
        self._check_names()

    def _check_names(self) -> None:
        """Refuse two recordings of the same name (their frames would share a folder)."""
        from lsn.commands.frames import recording_name

        if not self.nested:
            return
        seen: dict[str, str] = {}
        for path in self.recordings:
            other = seen.setdefault(recording_name(Path(path)), path)
            if other != path:
                raise UsageError(f"{self._option()}: the recordings {other!r} and {path!r} "
                                 f"have one name, {recording_name(Path(path))!r}, and their "
                                 f"frames would share OUT/{recording_name(Path(path))}/: "
                                 "give another --out for one of them, or rename one")

    def _option(self) -> str:
        options = self.content["options"]
        return next((o for o in RECORDING_OPTIONS if options.get(o) is not None), "--out")

    def _compare(self) -> None:
        if not self.path.is_file():
            raise UsageError(f"--out {str(self.path.parent)!r}: holds outputs but no "
                             f"{MANIFEST}, so what made them is not known: --overwrite "
                             "makes every frame again, or give another --out")
        try:
            self.recorded = json.loads(self.path.read_text())
            recorded = {"lsn": self.recorded["lsn"], "options": dict(self.recorded["options"])}
        except (ValueError, KeyError, TypeError) as error:
            raise UsageError(f"--out: {str(self.path)!r} is not an lsn run manifest "
                             f"({type(error).__name__}: {error}): --overwrite makes every "
                             "frame again and writes it anew") from None
        differences = []
        if recorded["lsn"] != self.content["lsn"]:
            differences.append(f"lsn {recorded['lsn']} (this run: {self.content['lsn']})")
        ours = self.content["options"]
        for option in sorted(set(recorded["options"]) | set(ours)):
            old, new = recorded["options"].get(option), ours.get(option)
            if old != new and (option not in RECORDING_OPTIONS or (old is None) != (new is None)):
                differences.append(f"{option} {_shown(old)} (this run: {_shown(new)})")
        if differences:
            self._refuse(differences)
        before = sorted(set().union(*(_listed(recorded["options"].get(option))
                                      for option in RECORDING_OPTIONS)))
        recordings = sorted(set(before) | set(self.recordings))
        if len(before) == 1 and recordings != before:
            option = self._option()
            self._refuse([f"{option} {before[0]} (this run: {_shown(ours[option])}): the "
                          "frames of one recording are named without it, those of several "
                          "RECORDING/NAME (give them all to the first run into --out)"])
        self.recordings = recordings
        option = self._option()
        if option in RECORDING_OPTIONS:  # the manifest lists the folder's recordings
            ours[option] = recordings[0] if len(recordings) == 1 else recordings

    def write(self, network_sha256: str) -> None:
        """Record this run (atomically; unchanged, the file is left as it is), refusing
        (UsageError) weights other than those the folder's frames were made with."""
        from lsn.files import atomic_write_bytes

        recorded = (self.recorded or {}).get("network_sha256")
        if recorded not in (None, network_sha256) and not self.overwrite:
            self._refuse([f"network weights sha256 {recorded[:12]} (this run: "
                          f"{network_sha256[:12]})"])
        content = {**self.content, "network_sha256": network_sha256}
        if content != self.recorded:
            atomic_write_bytes(self.path, (json.dumps(content, indent=2, sort_keys=True)
                                           + "\n").encode())
        self.recorded = content
