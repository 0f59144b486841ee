stages:
  code:
    # The source files each command below runs, with their hashes (pipeline/code_fingerprint.py):
    # a stage depends on processed/code/<its command>.json, so editing a module reruns exactly
    # the stages whose commands import it.
    cmd: >-
      python -m pipeline code --out processed/code
      sample decode mask vectorize precompute release charts interactions smudges pen
    deps:
      - pipeline
    outs:
      - processed/code
  sample:
    # The sample session is generated, not committed: deterministic per params.yaml seed.
    # ${sample.paints} and ${charts.paints}: the measured paint table the charts are mixed from.
    cmd: python -m pipeline sample --out raw/sample
    deps:
      - processed/code/sample.json
      - ${sample.paints}
    params:
      - sample
      - decode.px_per_mm
      - charts.n
    outs:
      - raw/sample
  decode:
    foreach: ${sessions}
    do:
      cmd: >-
        python -m pipeline decode raw/${key} --session ${key}
        --out processed/decode/${key}
      deps:
        - processed/code/decode.json
        - raw/${key}
      params:
        - decode
        - sessions.${key}
      outs:
        - processed/decode/${key}
  mask:
    foreach: ${libraries}
    do:
      cmd: >-
        python -m pipeline mask processed/decode/${item.session}/${item.captures}*.exr
        --matte ${item.matte} --library ${key} --out processed/mask/${key}
      deps:
        - processed/code/mask.json
        - processed/decode/${item.session}
      params:
        - mask
        - libraries.${key}
      outs:
        - processed/mask/${key}
  vectorize:
    foreach: ${libraries}
    do:
      cmd: >-
        python -m pipeline vectorize processed/mask/${key} --library ${key}
        --annotations raw/annotations/${key} --out processed/vectorize/${key}
      deps:
        - processed/code/vectorize.json
        - processed/mask/${key}
        - raw/annotations/${key}
      params:
        - vectorize
        - libraries.${key}
      outs:
        # Kept between runs: unchanged exemplars are skipped by content hash, so editing
        # one annotation rebuilds only that exemplar.
        - processed/vectorize/${key}:
            persist: true
  precompute:
    foreach: ${libraries}
    do:
      cmd: >-
        python -m pipeline precompute processed/mask/${key} processed/vectorize/${key}
        --library ${key} --out processed/precompute/${key}
      deps:
        - processed/code/precompute.json
        - processed/mask/${key}
        - processed/vectorize/${key}
      params:
        - precompute
        - libraries.${key}.sdf
      outs:
        # Kept between runs: unchanged exemplars are skipped by content hash.
        - processed/precompute/${key}:
            persist: true
  release:
    foreach: ${libraries}
    do:
      cmd: python -m pipeline release --name ${key} --version ${item.version}
      deps:
        - processed/code/release.json
        - processed/mask/${key}
        - processed/vectorize/${key}
        - processed/precompute/${key}
      params:
        - libraries.${key}
        - decode
        - mask
        - vectorize
        - precompute
      outs:
        # Kept: a rerun that builds other bytes under a released version stops and asks
        # for a version bump instead of changing the release.
        - processed/libraries/${key}/${item.version}:
            persist: true
  charts:
    foreach: ${pigments}
    do:
      cmd: >-
        python -m pipeline charts processed/decode/${item.session}/${item.captures}*.exr
        --params --out processed/charts/${key}
      deps:
        - processed/code/charts.json
        - ${charts.paints}
        - processed/decode/${item.session}
      params:
        - charts.n
        - charts.paints
        - charts.primaries
      outs:
        - processed/charts/${key}
  release_pigment:
    foreach: ${pigments}
    do:
      cmd: python -m pipeline release --kind pigment --name ${key} --version ${item.version}
      deps:
        - processed/code/release.json
        - processed/charts/${key}
      params:
        - pigments.${key}
        - charts
      outs:
        # Kept: a rerun that builds other bytes under a released version stops and asks
        # for a version bump instead of changing the release.
        - processed/libraries/${key}/${item.version}:
            persist: true
  interactions:
    foreach: ${smears}
    do:
      cmd: >-
        python -m pipeline interactions processed/decode/${item.session}/${item.captures}*.exr
        --out processed/interactions/${key}
      deps:
        - processed/code/interactions.json
        - processed/decode/${item.session}
      params:
        - vectorize
        - mask.cell_inset_mm
        - smears.${key}
      outs:
        - processed/interactions/${key}
  smudges:
    foreach: ${smudges}
    do:
      # Each before photo is registered to its after photo (raw), rectified by its decode.
      cmd: >-
        python -m pipeline smudges raw/${item.session}/${item.captures}*-before.dng
        --decoded processed/decode/${item.session} --out processed/smudges/${key}
      deps:
        - processed/code/smudges.json
        - raw/${item.session}
        - processed/decode/${item.session}
      params:
        - vectorize
        - interactions
        - decode.px_per_mm
        - mask.cell_inset_mm
        - smudges.${key}
      outs:
        - processed/smudges/${key}
  release_smear:
    foreach: ${smears}
    do:
      cmd: python -m pipeline release --kind smear --name ${key} --version ${item.version}
      deps:
        - processed/code/release.json
        - processed/interactions/${key}
      params:
        - smears.${key}
        - decode
        - mask
        - vectorize
        - interactions
      outs:
        # Kept: a rerun that builds other bytes under a released version stops and asks
        # for a version bump instead of changing the release.
        - processed/libraries/${key}/${item.version}:
            persist: true
  release_smudge:
    foreach: ${smudges}
    do:
      cmd: python -m pipeline release --kind smudge --name ${key} --version ${item.version}
      deps:
        - processed/code/release.json
        - processed/smudges/${key}
      params:
        - smudges.${key}
        - decode
        - mask
        - vectorize
        - interactions
      outs:
        # Kept: a rerun that builds other bytes under a released version stops and asks
        # for a version bump instead of changing the release.
        - processed/libraries/${key}/${item.version}:
            persist: true
  sample_pen:
    # The sample artists' pen recordings (HelpingHand, §2.3): generated, not committed;
    # deterministic per params.yaml.
    cmd: python -m pipeline pen simulate --out raw/sample_pen
    deps:
      - processed/code/pen.json
    params:
      - sample_pen
    outs:
      - raw/sample_pen
  pen:
    foreach: ${pens}
    do:
      cmd: >-
        python -m pipeline pen strokes ${item.recordings} --name ${key}
        --out processed/pen/${key}
      deps:
        - processed/code/pen.json
        - ${item.recordings}
      params:
        - pen
        - pens.${key}
      outs:
        - processed/pen/${key}
  release_pen:
    foreach: ${pens}
    do:
      cmd: python -m pipeline release --kind pen --name ${key} --version ${item.version}
      deps:
        - processed/code/release.json
        - processed/pen/${key}
      params:
        - pen
        - pens.${key}
      outs:
        # Kept: a rerun that builds other bytes under a released version stops and asks
        # for a version bump instead of changing the release.
        - processed/libraries/${key}/${item.version}:
            persist: true
