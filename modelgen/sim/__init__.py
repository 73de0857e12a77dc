"""The simulation stage: the plant against a compliant wall, experiments as data, figures of
merit and reports, and the paper end to end (``reproduce``)."""
