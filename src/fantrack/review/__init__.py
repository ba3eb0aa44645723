"""``fantrack review``: the edit model of one review, its jobs, its files, the HTTP
server and the page it serves.
"""
