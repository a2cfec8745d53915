"""The closed loop: the Run record, its metrics, the engines (reference runner, fused compiled loop, real-time loop) and the one place that chooses between them."""
