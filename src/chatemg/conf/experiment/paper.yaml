# @package _global_
# The paper's settings on the public stand-ins: 1000 synthetic windows per intent, 5 subjects
# adapted to in every scenario (5 folds in the subject scenario), three intent-inferral
# recordings per subject, the
# paper-size generator on a GPU (trainer=gpu). Hours on a GPU; not meant for a CPU.
defaults:
  - override /data: public
  - override /generator: chatemg_paper
  - override /trainer: gpu

data:
  by_scenario:
    condition:
      spec:
        held_out_subjects: &myo5
          - EvaluationDataset/Female0
          - EvaluationDataset/Male0
          - EvaluationDataset/Male1
          - EvaluationDataset/Male2
          - EvaluationDataset/Male3
    subject:
      spec:
        held_out_subjects: *myo5
    session:
      spec:
        held_out_subjects: [subject0, subject1, subject2, subject3, subject4]
scenario:
  spec:
    max_infer_per_subject: 3
n_synthetic: 1000

hydra:
  mode: MULTIRUN
  sweeper:
    params:
      scenario: condition,session,subject
      classifier: lda,rf,transformer
      method: self,finetune,synthetic
