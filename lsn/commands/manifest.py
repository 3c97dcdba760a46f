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
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from lsn.commands import UsageError

MANIFEST = "lsn-run.json"

NOT_OUTPUT_OPTIONS = ("command", "run", "out", "out_bag", "overwrite", "device", "threads")
"""``lsn infer``'s options (argparse ``dest``) that change no frame's outputs: where they go,
whether to redo them, how fast they are made. Every other option is recorded and compared:
an option added to ``lsn infer`` that changes nothing written belongs here."""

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
        if dest in PATH_OPTIONS and isinstance(value, str) and Path(value).exists():
            value = str(Path(value).resolve())
        options[SPELLING.get(dest, "--" + dest.replace("_", "-"))] = value
    return json.loads(json.dumps(options, default=str))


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

    def _refuse(self, differences: list[str]) -> None:
        raise UsageError(f"--out {str(self.path.parent)!r}: its frames were made otherwise "
                         f"({MANIFEST}): " + "; ".join(differences)
                         + "; --overwrite makes every frame again with this run's options, or "
                         "give another --out")

    def check(self, has_outputs: bool) -> None:
        """Refuse (UsageError) a folder with outputs (``has_outputs``) whose manifest holds
        other options or another lsn, or that has none; a folder without outputs, or with
        ``--overwrite``, is not refused (its manifest is written anew)."""
        if self.overwrite or not has_outputs:
            return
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
            if old != new:
                differences.append(f"{option} {_shown(old)} (this run: {_shown(new)})")
        if differences:
            self._refuse(differences)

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
