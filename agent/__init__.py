"""The fire-brigade agent: world model, FireView, decision module, tactics and the kernel client."""
