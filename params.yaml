# Every tunable of the pipeline, grouped by stage (DVC reads these as stage params).
sample:
  seed: 7
  camera: Nikon 5100 (NPL)
  illuminant: D65
  tilt_max_deg: 20.0
  media: [dry_brush, watercolour, charcoal]

decode:
  px_per_mm: 10.0
  # Nominal reflectance of the sheet's white reference card and grey card.
  white_reflectance: 0.90
  grey_reflectance: 0.18
  # Colour correction fitted on a visible ColorChecker: root_polynomial_2 | linear_3x3.
  correction_model: root_polynomial_2
