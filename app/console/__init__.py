"""The Textual operator console (``handover console``)."""
