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
  mask:
    foreach: ${libraries}
    do:
      cmd: >-
        python -m pipeline mask processed/decode/${item.captures}-*.exr
        --matte ${item.matte} --out processed/mask/${key}
      deps:
        - processed/decode
        - pipeline/masking
        - pipeline/capture/sheet.py
      params:
        - mask
        - libraries.${key}
      outs:
        - processed/mask/${key}
  vectorize:
    foreach: ${libraries}
    do:
      cmd: >-
        python -m pipeline vectorize processed/mask/${key}
        --annotations raw/annotations/${key} --out processed/vectorize/${key}
      deps:
        - processed/mask/${key}
        - raw/annotations/${key}
        - pipeline/vectorize
        - pipeline/annotation
      params:
        - vectorize
      outs:
        - processed/vectorize/${key}
