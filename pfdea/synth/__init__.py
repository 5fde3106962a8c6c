"""Synthetic, anatomically shaped phantom data, written in the documented data layout.

:mod:`pfdea.synth.specimens` makes in-vitro specimens (Aims 1-2: knee surfaces, registration cubes,
digitiser trials, pressure film); :mod:`pfdea.synth.cohort` makes the gait cohort (Aim 3: MR and CT
surfaces, landmarks, biplane X-ray frames), with full-thickness cartilage lesions in the OA knees
(:mod:`pfdea.synth.lesions`); :mod:`pfdea.synth.example` is the small memoised example
specimen used by docstrings and tests. Everything here is SYNTHETIC. Analysis code reads what the
generator writes through :mod:`pfdea.layout`, like any user's own data; it never imports this package.
"""
