"""One-off measurements behind figures quoted in issue notes: alternatives tried and not kept. Each script
prints its own table; none is part of `make bench`."""
