# A folder of the authors' per-recording CSVs (100 Hz envelope), optional recordings.csv
# manifest (path, subject, session, condition). Set data.root=PATH.
name: chatemg_csv
root: ???
options:
  filtering:
    _target_: chatemg.data.envelope.MedianFilter
    kernel: 9
    edge: nearest
