"""Evaluation: forecasters (the model and the kinematic baselines behind one interface), the evaluator
computing the field's metrics on a dataset split, reports and the ablation runner."""
