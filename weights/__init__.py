"""vkflow's weight format: canonical RAFT tensor names in a safetensors file (see convert.py)."""
