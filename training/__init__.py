"""vkflow's PyTorch trainer: datasets, RAFT augmentations, the paper's low-light framework,
schedules, distributed training and export to vkflow weights."""
