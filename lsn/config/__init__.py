"""Configuration: the registries of components, their pydantic specs and the named presets
(one per row of the paper's tables); :mod:`lsn.build` assembles them.
"""
