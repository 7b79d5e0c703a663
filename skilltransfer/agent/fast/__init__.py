"""The hand-written fast path of the SQL agent (CPU); the spec is `skilltransfer.agent.sql`."""
