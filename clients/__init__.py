"""Clients of the controller service: :class:`etasl.clients.client.EtaslClient` (Python), the ``etasl``
subcommands upload, activate, input, measure, control, watch, status and ls (:mod:`etasl.clients.cli`)."""
