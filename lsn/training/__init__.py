"""Training: the Trainer (the feedback loop and the paper's losses; DDP under ``torchrun``),
the run specs of ``lsn train``, and the training of the depth-completion baselines. (The
checkpoint format is :mod:`lsn.checkpoint`, below it: the weights' loaders read it too.)
"""
