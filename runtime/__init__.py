"""Runtime: device cache, ray-guided producer and cone-tracing renderer."""
