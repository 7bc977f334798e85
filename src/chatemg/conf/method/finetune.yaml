# Pre-train on the fold's generator-training recordings, then adapt on the support set.
name: finetune
