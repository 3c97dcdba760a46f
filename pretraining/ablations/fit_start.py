"""A table's start fitted to a row whose architecture differs from it (issue 41: Table 6's
rows from the supervised neutral start, which has the late-fusion Lidar branch):

    python pretraining/ablations/fit_start.py START.safetensors SPEC OUT.safetensors

``lsn train --init`` loads a start strictly (every tensor by name and shape), so the
no-fusion row (no Lidar branch, no hint plane: the cost volume's first 3D convolution has
fewer input channels) and the early-fusion row (a Lidar channel more at the image encoder's
input) cannot load Table 4's ``neutral-supervised.safetensors`` as it is. This writes the
start re-laid for SPEC's model by :func:`lsn.ablation.start_weights` (what the first design
did for every row): the tensors both networks have are copied, the input channels both have
are copied, a new input channel starts at zero (it adds nothing yet), a layer only SPEC's
model has keeps the seeded initialisation. Deterministic (seeded), so a rerun writes the
same file; tables.sh writes it once beside the table's runs.
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

from lsn.ablation import start_weights
from lsn.model import LidarStereoNet
from lsn.pretrained import load_weights, read_weights, save_weights
from lsn.training.run_spec import run_spec, shipped_spec


def main(argv: list[str]) -> int:
    if len(argv) != 3:
        print(__doc__.split("\n\n")[1], file=sys.stderr)
        return 2
    start, name, out = argv
    source = Path(name) if Path(name).is_file() else shipped_spec(name)
    if source is None or not Path(start).is_file():
        print(f"fit_start.py: expected a start file and a run spec, got {start!r} {name!r}",
              file=sys.stderr)
        return 2
    spec = run_spec(source).model
    state = start_weights(spec, SimpleNamespace(init=start))
    net = LidarStereoNet.from_spec(spec)
    load_weights(net, state, "fitted start")  # strict: the state is the model's own
    have = read_weights(start).state_dict
    own = net.state_dict()
    copied = sum(1 for k, v in have.items() if k in own and own[k].shape == v.shape)
    save_weights(out, net, spec,
                 notes=f"{start} fitted to {name} by pretraining/ablations/fit_start.py "
                 f"(lsn.ablation.start_weights): {copied} of {len(own)} tensors copied as "
                 f"they are, re-laid input channels copied, new ones zero")
    print(f"fit_start.py: {out}: {copied} of {len(own)} tensors of {name} copied from {start}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
