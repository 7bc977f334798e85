# Transfer: generators (and Fine-tune's pre-training) learn from one dataset, the
# intent-inferral recordings come from another - e.g. public healthy data for training and a
# lab's own patients' CSVs for adaptation:
#   scenario=transfer scenario.train_data=myoarmband scenario.infer_data=chatemg_csv \
#     data.infer_root=PATH
# train_data / infer_data name conf/data options; data.train_root / data.infer_root replace
# their roots. Both go through their own reader's preprocessing (the same envelope recipe).
defaults:
  - override /data@_global_.data: transfer

name: transfer
train_data: myoarmband
infer_data: chatemg_csv
train_filter: null  # metadata filter on the training dataset, e.g. {condition: training0}
infer_filter: null  # metadata filter on the intent-inferral dataset
support_seconds: null
query: same_recording
spec: {}
