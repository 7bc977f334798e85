# The points of experiment=ablation: knob -> value -> what the point sets over the experiment's
# baseline (a dotted key and its value; a "/group" key chooses that group's config). Each point
# is the option <knob>_<value> of the config group `ablation` (chatemg/conf/__init__.py), e.g.
# +ablation=temperature_0.6, and its runs are tagged ablation_knob / ablation_value. Most knobs
# have a value that is the baseline's own, so their rows in the report hold the baseline too.
# Values are quoted: they are the tags' text ("on", not YAML's true).
reference:  # what every other point is read against
  "self_balanced": {/method: self_balanced}  # the control: Self, its intents equal in number
  "self": {/method: self}  # no synthetic data: the Self baseline
  "jitter": {/generator: jitter}  # jitter augmentation instead of a generator
rotation:
  "on": {generator.train.rotations: 8}  # all 8 channel rotations in training
  "off": {generator.train.rotations: 1}  # the recorded channel order only
flip:
  "off": {generator.train.flip: false}
  "on": {generator.train.flip: true}  # reversed channel order too
temperature:
  "0.6": {generator.temperature: 0.6}
  "0.8": {generator.temperature: 0.8}
  "1.0": {generator.temperature: 1.0}
top_k:
  "50": {generator.top_k: 50}
  "200": {generator.top_k: 200}
  "none": {generator.top_k: null}  # the whole vocabulary
prompt:  # steps of a 64-step window: 50, 100 and 150 of the paper's 256
  "13": {prompt_length: 13}
  "25": {prompt_length: 25}
  "38": {prompt_length: 38}
n_synthetic:  # windows per intent
  "100": {n_synthetic: 100}
  "300": {n_synthetic: 300}
  "1000": {n_synthetic: 1000}
size:
  "cpu": {generator.model.name: chatemg}  # 4 blocks x 64 wide, ~1.0M parameters
  "large": {generator.model.name: chatemg, generator.model.n_layer: 6, generator.model.n_embd: 128}
# value_embedding: smooth = value tables started as cosines of the value (the recipe's),
# learned = random (the reference's)
value_embedding:
  "smooth": {generator.model.value_embedding: smooth}
  "learned": {generator.model.value_embedding: learned}
# step_prior: momentum = a learned logit per change from the current value for each previous
# change, started at the two-step Markov chain of changes (the recipe's); on = one row for every
# previous change, started at the one-step-change histogram; off = the value head alone (the
# reference's)
step_prior:
  "momentum": {generator.model.step_prior: true, generator.model.momentum_reach: 20}
  "on": {generator.model.step_prior: true, generator.model.momentum_reach: 0}
  "off": {generator.model.step_prior: false, generator.model.momentum_reach: 0}
kl_weight:  # of the variational generator
  "0.001": {/generator: variational, generator.model.kl_weight: 0.001}
  "0.01": {/generator: variational, generator.model.kl_weight: 0.01}
  "0.1": {/generator: variational, generator.model.kl_weight: 0.1}
