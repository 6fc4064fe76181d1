"""Learning half of PlanNetX: expert datasets, models (BC, PlanNetX, PlanNetXEnc), training,
evaluation and checkpoints. ``dataset`` and ``normalize`` are numpy-only; the rest imports torch."""
