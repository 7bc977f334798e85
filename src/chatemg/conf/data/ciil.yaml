# CIIL ElectrodeShift in its original layout; raw 200 Hz int8 -> 100 Hz envelope (docs/data.md).
name: ciil
root: ${oc.env:CHATEMG_DATA_DIR,data}/ciil
options:
  stitch: true
  envelope:
    _target_: chatemg.data.envelope.MyoEnvelope
    remove_dc: true
    statistic: mean
    window: 20
    decimation: 2
    phase: 1
    gain: 11.0
  filtering:
    _target_: chatemg.data.envelope.MedianFilter
    kernel: 9
    edge: nearest
