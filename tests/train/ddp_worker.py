"""One rank of the 2-process test: ``torchrun --nproc_per_node 2 ddp_worker.py OUT RESULTS``.

Each rank trains the tiny model for 3 steps under the same Trainer as a single process
(DistributedDataParallel, gloo) on a 2-frame dataset, so the ranks see different frames,
with a NaN loss at step 2 on rank 1 alone. It saves to ``RESULTS/rank{r}.pt`` its
parameters before and after (not the batch-norm statistics, which each rank updates on its
own frames), the frames it saw, the steps it skipped and its warnings.
"""

import dataclasses
import sys
import warnings
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))

from train_helpers import SIZE, tiny_model  # noqa: E402

from lsn.data.synthetic import SyntheticScenes  # noqa: E402
from lsn.training.trainer import Trainer, TrainOptions  # noqa: E402


class Seen(SyntheticScenes):
    """Remembers the names of the frames it served."""

    seen: list[str] = []

    def __getitem__(self, index):
        sample = super().__getitem__(index)
        self.seen.append(sample["name"])
        return sample


def main(out: str, results: str, steps: int = 3) -> None:
    torch.set_num_threads(1)
    data = Seen(length=2, size=SIZE, max_disparity=12, seed=2)
    trainer = Trainer(tiny_model(), data, out_dir=out, device="cpu", progress=False,
                      options=TrainOptions(steps=steps, checkpoint_every=steps))
    if trainer.rank == 1:  # a NaN on one rank only: every rank must skip that step
        loss = trainer.loss

        def poisoned(*args, **kwargs):
            out = loss(*args, **kwargs)
            if kwargs["step"] + 1 == 2:
                out = dataclasses.replace(out, total=out.total * float("nan"))
            return out

        trainer.loss = poisoned
    before = {k: v.detach().clone() for k, v in trainer.net.named_parameters()}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        records = trainer.fit()
    after = {k: v.detach().clone() for k, v in trainer.net.named_parameters()}
    torch.save({"rank": trainer.rank, "world": trainer.world, "before": before, "after": after,
                "seen": list(data.seen), "skipped": [r["step"] for r in records if r.get("skipped")],
                "warnings": [str(w.message) for w in caught],
                "ddp": isinstance(trainer.model, torch.nn.parallel.DistributedDataParallel),
                "backend": torch.distributed.get_backend()},
               Path(results) / f"rank{trainer.rank}.pt")
    torch.distributed.barrier()
    torch.distributed.destroy_process_group()


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
