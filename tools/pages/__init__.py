"""The page writers: every generated table and page of README.md and docs/, written from the records it names."""
