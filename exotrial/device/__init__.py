"""exotrial.device"""
