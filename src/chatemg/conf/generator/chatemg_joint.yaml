# ChatEMG with the channels of a step drawn jointly: generator=chatemg's recipe (the defaults
# below: the same network, prior, learning rate, budget and sampling) with model.joint_channels,
# so that channel k of a step is drawn after channels 0..k-1 of that step and reads their changes
# (clipped to +-model.joint_reach): a latent shift added to the head and a logit per change from
# the current value, one row of a table per (channel position, change), started at zero
# (chatemg.generators.networks.model). Taught with the true same-step changes (teacher forcing);
# sampling keeps the one batched transformer pass and its cache per step and re-runs only the
# head once per channel. The plain rotation draws every channel alone, so its generated changes
# do not correlate across channels at one step; real ones do (issue 49).
# Eager decoding only: compile "auto" decodes eagerly, and naming an engine (inductor,
# openvino, onnxruntime) is refused with an error naming model.joint_channels.
defaults:
  - chatemg
  - _self_

model:
  joint_channels: true
  joint_reach: 20
compile: "off"
display:
  label: ChatEMG (joint)
  order: 120
  primary: true  # a ChatEMG model: its comparisons make a table's primary family
  colour: darkcyan  # teal is the flow generator's; C0-C9 are taken
