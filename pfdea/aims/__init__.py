"""The study: one module per aim of the dissertation, each reading ``data/raw`` like any user.

===============================  ==================================================  ========
module                           reproduces                                          notebook
===============================  ==================================================  ========
:mod:`pfdea.aims.repeatability`  Aim 1: rig repeatability (ch. 3, Tables 3.1-3.3)    01
:mod:`pfdea.aims.validation`     Aim 2: model building and film validation (ch. 4)   02, 03
:mod:`pfdea.aims.gait`           Aim 3: the gait cohort (ch. 5, App. D)              04
:mod:`pfdea.aims.sensitivity`    Appendix C and kinematic uncertainty                05
:mod:`pfdea.aims.seating`        load-driven Aim 2 and Appendix C (beyond the seed)  07
:mod:`pfdea.aims.lesions`        lesion-aware contact in the OA knees (beyond)       04
:mod:`pfdea.aims.study`          orchestration (``pfdea run``)                       all
===============================  ==================================================  ========

Each aim exposes ``build(raw_dir, params=None) -> StudyTables`` (:mod:`pfdea.aims.tables`). The aims
use the toolkit (``pfdea.contact``, ``pfdea.stats``, ...) and never the synthetic-data generator.
"""
