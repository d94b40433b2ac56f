"""A QgsProcessingFeedback that keeps what an algorithm tells it: the info lines, the warnings and the
errors, for the tests to read; and the line processing.run puts before the message of a refusal."""

# processing.run's first line of a refusal by checkParameterValues, before the algorithm's own message
REFUSED = "Unable to execute algorithm\n"


def recording_feedback():
    """A fresh feedback keeping `infos`, `warnings` and `errors` (QGIS must be up: the class is made here)."""
    from qgis.core import QgsProcessingFeedback

    class Recording(QgsProcessingFeedback):
        def __init__(self):
            super().__init__()
            self.infos, self.warnings, self.errors = [], [], []

        def pushInfo(self, info):  # noqa: N802 - QGIS's name
            self.infos.append(info)
            super().pushInfo(info)

        def pushWarning(self, warning):  # noqa: N802 - QGIS's name
            self.warnings.append(warning)
            super().pushWarning(warning)

        def reportError(self, error, fatalError=False):  # noqa: N802 - QGIS's name
            self.errors.append(error)
            super().reportError(error, fatalError)

    return Recording()
