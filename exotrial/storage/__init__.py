"""exotrial.storage"""
