# The two datasets of scenario=transfer (conf/scenario/transfer.yaml names them); null roots
# keep each data config's own root.
name: transfer
train_root: null
infer_root: null
