"""MQTT adapter: peer state and detections over aiomqtt."""
