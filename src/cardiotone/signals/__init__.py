"""Beats from ECG and arterial-pressure signals: detection by consensus of published
detectors, ectopic and artifact classes of the intervals, per-beat pressure, and the file
formats users bring. The only sub-package that reads signal samples; it never imports the
models or the inference."""
