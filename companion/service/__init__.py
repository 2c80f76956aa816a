"""The onboard daemon: settings, tracking loop, safety supervisor, flight recorder."""
