"""OpenCL plumbing: device selection, program cache, device struct layouts."""
