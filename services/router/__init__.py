"""Router: a Python Zenoh session in router mode, for deployments across machines.

zenohd cannot be installed here; this process stands in for it. Its bus
settings (listen endpoints, TLS, credentials, ACL) come from the profile's bus
table or ``--zenoh-config``.
"""
