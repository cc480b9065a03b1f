"""The robust SQP: the NLP, its QP, the iteration, and the solve strategies around it."""
