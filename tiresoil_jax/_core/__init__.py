"""Shared machinery with no physics: parameter pytrees, status codes, input validation, units,
scalar root-finders, polynomial sin/cos/arcsin, device sharding. Private: nothing here is public API.
"""
