"""Files: sessions, correspondences CSV, ray tables, model exports. Every write is atomic."""
