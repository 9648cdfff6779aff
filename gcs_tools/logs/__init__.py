"""Flight records: the .tlog writer and reader, the logger, a .tlog as arrays on the vehicle's clock."""
