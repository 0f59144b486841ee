# Every tunable of the pipeline, grouped by stage (DVC reads these as stage params).
sample:
  seed: 7
  camera: Nikon 5100 (NPL)
  illuminant: D65
  tilt_max_deg: 20.0
  media: [dry_brush, watercolour, charcoal]
  # Decorative pattern sheets (ink: a main branch with leaves and curls, §4.4).
  decorative_sheets: 1
  # Colour-compositing charts (§5.4), by layer thickness: thin (h = 0.25) | thick (0.75),
  # painted from measured paints (shared data beside the checkout, never copied in).
  charts: [thin]
  paints: ../shared/data/pigments/golden_acrylic_KS.csv
  # Smear pairs (§3.5.2): pairs sheets of red strokes dragged over blue ones; smudge pairs:
  # pairs sheets of blue strokes photographed before and after a smudge (camera moved).
  smear_sheets: 1
  smudge_sheets: 1
  # Pairs painted per pairs sheet (of its 12 cells; the tests use full sheets).
  pairs_per_sheet: 4

# Sample libraries: which decoded captures (file-name prefix) each is built from, and its
# matte (opaque paint or charcoal; glaze for watercolour). dvc.yaml loops over these.
# kind and version go into the release; sdf switches the signed distance field on (§4.4.1).
libraries:
  dry_brush: {captures: shape-dry_brush, matte: opaque, kind: shape, version: 0.1.0, sdf: false}
  watercolour: {captures: shape-watercolour, matte: glaze, kind: shape, version: 0.1.0, sdf: false}
  charcoal: {captures: shape-charcoal, matte: opaque, kind: shape, version: 0.1.0, sdf: false}
  decorative: {captures: decorative-ink, matte: opaque, kind: decorative, version: 0.1.0, sdf: true}

# Pigment libraries (kind pigment): the chart capture (file-name prefix) they are fitted on.
pigments:
  acrylic_thin: {captures: chart-thin, version: 0.1.0}

# Interaction libraries (§3.5.2): smear (kind smear) and smudge (kind smudge) pairs, by
# the file-name prefix of their captures.
smears:
  smear: {captures: smear-red-blue, version: 0.1.0}
smudges:
  smudge: {captures: smudge-blue, version: 0.1.0}

charts:
  # Base paints per chart: an (N + 1) × (N + 1) grid of cells.
  n: 8
  # Primaries of the Kubelka–Munk model (§5.5.3).
  k: 3
  # The measured paints the charts are mixed from: the charts stage corrects the cells'
  # colours for them (pipeline/charts/paint_correction.py; shared data, never copied in).
  paints: ../shared/data/pigments/golden_acrylic_KS.csv
  primaries: [PhthaloBlueRedShade, PyrroleRed, HansaYellowOpaque, BoneBlack, TitaniumWhite]

decode:
  px_per_mm: 10.0
  # Nominal reflectance of the sheet's white reference card and grey card.
  white_reflectance: 0.90
  grey_reflectance: 0.18
  # Colour correction fitted on a visible ColorChecker: root_polynomial_2 | linear_3x3.
  correction_model: root_polynomial_2

mask:
  # Exemplars are cut from each sheet cell shrunk by this inset (avoids the printed outline).
  cell_inset_mm: 1.0
  # Radius that closes the paper between dry-brush bristle marks into one stroke region.
  closing_mm: 0.5
  # Binary mask = alpha above this (after closing and hole filling).
  mask_threshold: 0.4
  # Holes up to this size are filled (pores of a dry brush); larger ones (a curl) stay open.
  max_hole_mm2: 4.0
  # Regions smaller or thinner than this are specks, digits, labels or printed marks.
  min_area_mm2: 25.0
  min_half_width_mm: 1.0
  # Paper kept around each exemplar's mask.
  margin_mm: 2.0

vectorize:
  # §4.4.2 edge weight w = |v| (1 + k (w_f (1 - f^p) + w_c (1 - c)) + w_d (1 - DT/DT_max)).
  w_f: 10.0
  w_c: 3.0
  p: 4.0
  # Centring term (ARCHITECTURE.md §5): keeps the path in the middle of a brush stroke.
  # 40, not the prototype's 10: simulated spines' worst max distance 9.8 → 7.1 px, and the
  # real scan's median offset 0.009 of the width.
  w_d: 40.0
  # The spine is solved in the mask closed by this radius (wide bristle gaps of real strokes).
  region_closing_px: 10
  # Graph = that region grown by this many px.
  band_px: 3
  # Edge tangent flow (Kang et al. 2007): kernel half size and passes.
  etf_radius_px: 5
  etf_iterations: 3
  # Beyond this misfit (px) the quartic gives way to degrees 5-8, then to the smoothed path.
  max_fit_residual_px: 3.0
  # Spine samples every spacing_px, 30 to 100 of them (§3.5.1).
  sample_spacing_px: 6.0
  samples_min: 30
  samples_max: 100
  # Outline = mask contour grown by this margin (§3.5.1 keeps boundary effects).
  outline_margin_px: 2
  # A clicked end point may lie this far off the stroke; farther is an error.
  snap_tolerance_px: 30
  # Pieces smaller than this (px) do not count when checking a mask is one piece.
  min_piece_px: 200
  # Finest MBA lattice spacing for uv.
  mba_finest_px: 2.0

interactions:
  # Smudges' blending-attenuation mask (§3.5.2): Ω's left, upper and right sides blurred
  # by a Gaussian of this sigma.
  attenuation_mm: 1.0

precompute:
  # Gaussian pyramid levels and half size of the oriented neighbourhoods (§4.4.3).
  levels: 3
  neighbourhood_radius: 2
