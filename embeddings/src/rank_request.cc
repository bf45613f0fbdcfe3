namespace cage::embeddings {}
