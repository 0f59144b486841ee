stages:
  sample:
    # The sample session is generated, not committed: deterministic per params.yaml seed.
    # ${sample.paints} and ${charts.paints}: the measured paint table the charts are mixed from.
    cmd: python -m pipeline sample --out raw/sample
    deps:
      - ${sample.paints}
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/atomic.py
      - pipeline/capture/__init__.py
      - pipeline/capture/chart_grid.py
      - pipeline/capture/sheet.py
      - pipeline/cli.py
      - pipeline/cluster.py
      - pipeline/colorimetry/__init__.py
      - pipeline/colorimetry/cielab.py
      - pipeline/colorimetry/colour_science.py
      - pipeline/colorimetry/spectra.py
      - pipeline/colorimetry/srgb.py
      - pipeline/errors.py
      - pipeline/geometry.py
      - pipeline/morphology.py
      - pipeline/parallel.py
      - pipeline/params.py
      - pipeline/pigment/__init__.py
      - pipeline/pigment/km.py
      - pipeline/pigment/paints.py
      - pipeline/png.py
      - pipeline/progress.py
      - pipeline/simulate/__init__.py
      - pipeline/simulate/camera.py
      - pipeline/simulate/capture.py
      - pipeline/simulate/chart.py
      - pipeline/simulate/decorative.py
      - pipeline/simulate/dng.py
      - pipeline/simulate/media.py
      - pipeline/simulate/sample.py
      - pipeline/simulate/sample_command.py
      - pipeline/simulate/scene.py
      - pipeline/simulate/smear.py
      - pipeline/simulate/smudge.py
      - pipeline/simulate/strokes.py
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
        - raw/${key}
        - pipeline/decode
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/capture/__init__.py
        - pipeline/capture/sheet.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/colorimetry/__init__.py
        - pipeline/colorimetry/colour_science.py
        - pipeline/colorimetry/correction.py
        - pipeline/colorimetry/spectra.py
        - pipeline/colorimetry/srgb.py
        - pipeline/contact_sheet.py
        - pipeline/errors.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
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
        - processed/decode/${item.session}
        - pipeline/masking
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/capture/__init__.py
        - pipeline/capture/sheet.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/colorimetry/__init__.py
        - pipeline/colorimetry/cielab.py
        - pipeline/colorimetry/srgb.py
        - pipeline/contact_sheet.py
        - pipeline/errors.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/inputs.py
        - pipeline/morphology.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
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
        - processed/mask/${key}
        - raw/annotations/${key}
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/colorimetry/__init__.py
        - pipeline/colorimetry/srgb.py
        - pipeline/contact_sheet.py
        - pipeline/errors.py
        - pipeline/formats/__init__.py
        - pipeline/formats/annotation.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/inputs.py
        - pipeline/morphology.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
        - pipeline/vectorize/__init__.py
        - pipeline/vectorize/command.py
        - pipeline/vectorize/endpoints.py
        - pipeline/vectorize/etf.py
        - pipeline/vectorize/ribs.py
        - pipeline/vectorize/spine.py
        - pipeline/vectorize/stage.py
        - pipeline/vectorize/uv.py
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
        - processed/mask/${key}
        - processed/vectorize/${key}
        - pipeline/precompute
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/colorimetry/__init__.py
        - pipeline/colorimetry/srgb.py
        - pipeline/errors.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/inputs.py
        - pipeline/library/__init__.py
        - pipeline/library/features.py
        - pipeline/library/reader.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/progress.py
        - pipeline/vectorize/__init__.py
        - pipeline/vectorize/uv.py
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
        - processed/mask/${key}
        - processed/vectorize/${key}
        - processed/precompute/${key}
        - pipeline/library
        - pipeline/pigment
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/colorimetry/__init__.py
        - pipeline/colorimetry/cielab.py
        - pipeline/colorimetry/colour_science.py
        - pipeline/colorimetry/srgb.py
        - pipeline/contact_sheet.py
        - pipeline/errors.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/morphology.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
        - pipeline/release/__init__.py
        - pipeline/release/assemble.py
        - pipeline/release/command.py
        - pipeline/release/folder.py
        - pipeline/release/interaction.py
        - pipeline/release/pen.py
        - pipeline/release/pigment.py
        - pipeline/runtime/__init__.py
        - pipeline/runtime/brush.py
        - pipeline/runtime/canvas.py
        - pipeline/runtime/colour.py
        - pipeline/runtime/deco.py
        - pipeline/runtime/hand.py
        - pipeline/runtime/interaction.py
        - pipeline/runtime/matching.py
        - pipeline/runtime/preview.py
        - pipeline/runtime/query.py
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
        - ${charts.paints}
        - processed/decode/${item.session}
        - pipeline/charts
        - pipeline/colorimetry
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/capture/__init__.py
        - pipeline/capture/chart_grid.py
        - pipeline/capture/sheet.py
        - pipeline/cli.py
        - pipeline/contact_sheet.py
        - pipeline/decode/__init__.py
        - pipeline/decode/calibration.py
        - pipeline/decode/colorchecker.py
        - pipeline/errors.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/inputs.py
        - pipeline/params.py
        - pipeline/pigment/__init__.py
        - pipeline/pigment/km.py
        - pipeline/pigment/paints.py
        - pipeline/png.py
        - pipeline/progress.py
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
        - processed/charts/${key}
        - pipeline/library
        - pipeline/pigment
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/colorimetry/__init__.py
        - pipeline/colorimetry/cielab.py
        - pipeline/colorimetry/colour_science.py
        - pipeline/colorimetry/srgb.py
        - pipeline/contact_sheet.py
        - pipeline/errors.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/morphology.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
        - pipeline/release/__init__.py
        - pipeline/release/assemble.py
        - pipeline/release/command.py
        - pipeline/release/folder.py
        - pipeline/release/interaction.py
        - pipeline/release/pen.py
        - pipeline/release/pigment.py
        - pipeline/runtime/__init__.py
        - pipeline/runtime/brush.py
        - pipeline/runtime/canvas.py
        - pipeline/runtime/colour.py
        - pipeline/runtime/deco.py
        - pipeline/runtime/hand.py
        - pipeline/runtime/interaction.py
        - pipeline/runtime/matching.py
        - pipeline/runtime/preview.py
        - pipeline/runtime/query.py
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
        - processed/decode/${item.session}
        - pipeline/colorimetry
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/capture/__init__.py
        - pipeline/capture/sheet.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/contact_sheet.py
        - pipeline/decode/__init__.py
        - pipeline/decode/calibration.py
        - pipeline/errors.py
        - pipeline/formats/__init__.py
        - pipeline/formats/annotation.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/inputs.py
        - pipeline/interactions/__init__.py
        - pipeline/interactions/command.py
        - pipeline/interactions/exemplar.py
        - pipeline/interactions/region.py
        - pipeline/interactions/separate.py
        - pipeline/interactions/stage.py
        - pipeline/morphology.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
        - pipeline/vectorize/__init__.py
        - pipeline/vectorize/endpoints.py
        - pipeline/vectorize/etf.py
        - pipeline/vectorize/ribs.py
        - pipeline/vectorize/spine.py
        - pipeline/vectorize/stage.py
        - pipeline/vectorize/uv.py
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
        - raw/${item.session}
        - processed/decode/${item.session}
        - pipeline/colorimetry
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/capture/__init__.py
        - pipeline/capture/sheet.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/contact_sheet.py
        - pipeline/decode/__init__.py
        - pipeline/decode/calibration.py
        - pipeline/decode/raw_input.py
        - pipeline/errors.py
        - pipeline/formats/__init__.py
        - pipeline/formats/annotation.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/inputs.py
        - pipeline/interactions/__init__.py
        - pipeline/interactions/exemplar.py
        - pipeline/interactions/region.py
        - pipeline/interactions/registration.py
        - pipeline/interactions/separate.py
        - pipeline/interactions/smudge.py
        - pipeline/interactions/smudge_command.py
        - pipeline/interactions/stage.py
        - pipeline/morphology.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
        - pipeline/vectorize/__init__.py
        - pipeline/vectorize/endpoints.py
        - pipeline/vectorize/etf.py
        - pipeline/vectorize/ribs.py
        - pipeline/vectorize/spine.py
        - pipeline/vectorize/stage.py
        - pipeline/vectorize/uv.py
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
        - processed/interactions/${key}
        - pipeline/library
        - pipeline/pigment
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/colorimetry/__init__.py
        - pipeline/colorimetry/cielab.py
        - pipeline/colorimetry/colour_science.py
        - pipeline/colorimetry/srgb.py
        - pipeline/contact_sheet.py
        - pipeline/errors.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/morphology.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
        - pipeline/release/__init__.py
        - pipeline/release/assemble.py
        - pipeline/release/command.py
        - pipeline/release/folder.py
        - pipeline/release/interaction.py
        - pipeline/release/pen.py
        - pipeline/release/pigment.py
        - pipeline/runtime/__init__.py
        - pipeline/runtime/brush.py
        - pipeline/runtime/canvas.py
        - pipeline/runtime/colour.py
        - pipeline/runtime/deco.py
        - pipeline/runtime/hand.py
        - pipeline/runtime/interaction.py
        - pipeline/runtime/matching.py
        - pipeline/runtime/preview.py
        - pipeline/runtime/query.py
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
        - processed/smudges/${key}
        - pipeline/library
        - pipeline/pigment
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/colorimetry/__init__.py
        - pipeline/colorimetry/cielab.py
        - pipeline/colorimetry/colour_science.py
        - pipeline/colorimetry/srgb.py
        - pipeline/contact_sheet.py
        - pipeline/errors.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/morphology.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
        - pipeline/release/__init__.py
        - pipeline/release/assemble.py
        - pipeline/release/command.py
        - pipeline/release/folder.py
        - pipeline/release/interaction.py
        - pipeline/release/pen.py
        - pipeline/release/pigment.py
        - pipeline/runtime/__init__.py
        - pipeline/runtime/brush.py
        - pipeline/runtime/canvas.py
        - pipeline/runtime/colour.py
        - pipeline/runtime/deco.py
        - pipeline/runtime/hand.py
        - pipeline/runtime/interaction.py
        - pipeline/runtime/matching.py
        - pipeline/runtime/preview.py
        - pipeline/runtime/query.py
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
      - pipeline/formats
      - pipeline/library
      - pipeline/pen
      - pipeline/__init__.py
      - pipeline/__main__.py
      - pipeline/atomic.py
      - pipeline/cli.py
      - pipeline/errors.py
      - pipeline/geometry.py
      - pipeline/hashing.py
      - pipeline/params.py
      - pipeline/simulate/__init__.py
      - pipeline/simulate/pen.py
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
        - ${item.recordings}
        - pipeline/formats
        - pipeline/library
        - pipeline/pen
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/cli.py
        - pipeline/errors.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/params.py
        - pipeline/simulate/__init__.py
        - pipeline/simulate/pen.py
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
        - processed/pen/${key}
        - pipeline/library
        - pipeline/pigment
        - pipeline/__init__.py
        - pipeline/__main__.py
        - pipeline/atomic.py
        - pipeline/cli.py
        - pipeline/cluster.py
        - pipeline/colorimetry/__init__.py
        - pipeline/colorimetry/cielab.py
        - pipeline/colorimetry/colour_science.py
        - pipeline/colorimetry/srgb.py
        - pipeline/contact_sheet.py
        - pipeline/errors.py
        - pipeline/geometry.py
        - pipeline/hashing.py
        - pipeline/image_io.py
        - pipeline/morphology.py
        - pipeline/parallel.py
        - pipeline/params.py
        - pipeline/png.py
        - pipeline/progress.py
        - pipeline/release/__init__.py
        - pipeline/release/assemble.py
        - pipeline/release/command.py
        - pipeline/release/folder.py
        - pipeline/release/interaction.py
        - pipeline/release/pen.py
        - pipeline/release/pigment.py
        - pipeline/runtime/__init__.py
        - pipeline/runtime/brush.py
        - pipeline/runtime/canvas.py
        - pipeline/runtime/colour.py
        - pipeline/runtime/deco.py
        - pipeline/runtime/hand.py
        - pipeline/runtime/interaction.py
        - pipeline/runtime/matching.py
        - pipeline/runtime/preview.py
        - pipeline/runtime/query.py
      params:
        - pen
        - pens.${key}
      outs:
        # Kept: a rerun that builds other bytes under a released version stops and asks
        # for a version bump instead of changing the release.
        - processed/libraries/${key}/${item.version}:
            persist: true
