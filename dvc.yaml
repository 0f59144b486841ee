stages:
  sample:
    # The sample session is generated, not committed: deterministic per params.yaml seed.
    cmd: python -m pipeline sample --out raw/sample
    deps:
      - pipeline/simulate
      - pipeline/colorimetry
      - pipeline/capture/sheet.py
    params:
      - sample
      - decode.px_per_mm
    outs:
      - raw/sample
  decode:
    cmd: python -m pipeline decode raw/sample --out processed/decode
    deps:
      - raw/sample
      - pipeline/decode
      - pipeline/colorimetry
      - pipeline/capture/sheet.py
      - pipeline/image_io.py
    params:
      - decode
    outs:
      - processed/decode
